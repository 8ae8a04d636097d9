"""`sculptcam select-cutter`: the largest cutter that reaches every sample point."""

from __future__ import annotations

import click

from sculptcam.cli.options import (
    Progress,
    claim_output,
    echo_json,
    job_argument,
    json_option,
    quiet_option,
    workers_option,
)


@click.command("select-cutter")
@job_argument
@click.option(
    "--tools",
    "tools_file",
    required=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="YAML list of cutters (fields of the job's `cutter:`, optional `name`).",
)
@workers_option
@json_option
@quiet_option
def command(job_file, tools_file, workers, as_json, quiet):
    """Pick the largest cutter with a non-empty A-map at every sample point.

    Every cutter in TOOLS is evaluated on the job's samples, obstacles and
    machine (largest first: radius, then corner radius). Prints the selected
    cutter and, for each rejected one, where it fails (parameter regions of
    the inaccessible points) and why (the bounding constraint). Exit 3 when
    no cutter reaches every point. Each cutter's A-map shows its progress on
    stderr (a bar on a terminal, a line every tenth of the points in a log).

    Example: sculptcam select-cutter samples/chair_seat/job.yaml --tools samples/tools.yaml --json
    """
    from sculptcam.amap.regions import describe_region
    from sculptcam.errors import UnsafeError
    from sculptcam.job import load_job
    from sculptcam.pipeline.select import load_tools, select_cutter

    job = load_job(job_file)
    tools = load_tools(tools_file)
    claim_output(job.output)  # its samples.npz
    progress = Progress(quiet)
    result = select_cutter(
        job, tools, workers=workers, progress=lambda name: progress.bar(f"amap {name}", "points")
    )
    if as_json:
        echo_json(result)
    else:
        for entry in result["tools"]:
            if entry["accessible"]:
                click.echo(f"{entry['name']}: reaches every sample point")
            else:
                where = describe_region(entry["regions"][0])
                click.echo(f"{entry['name']}: {entry['count']} inaccessible points, e.g. {where}")
        if result["selected"]:
            click.echo(f"selected: {result['selected']}")
    if result["selected"] is None:
        raise UnsafeError("no cutter in the list reaches every sample point")
    return 0


COMMAND = command
