"""The only code that sees a `Job` or an artifact file.

`artifacts` holds the artifact names, the input keys and reuse; one adapter per
stage turns a job into the arrays and small dataclasses its stage package takes
(`sample`, `amap`, `paths`, `post`, `verify`, `select`), with `setup` for what
several of them share (the tool with its spindle, the part's boxes, the part
origin); `run` is the run order. The stage packages import none of this.
"""
