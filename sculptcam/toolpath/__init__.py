"""Tool paths: smoothness maps and the paper's §4–§5 planner, plus the iso-planar baseline.

Modules (layering: geometry, samples, amap results only — never postproc/verify):

- `posture` — posture along a cutting direction (§4.1): θ nearest the direction,
  smallest allowed λ, inverse-distance blend of the 12 nearest samples.
- `smap` — S-map at a point (§4.2): PCR to the samples in the outer ring of d₀,
  periodic linear interpolation in β.
- `stripwidth` — strip half-widths w_left/w_right of the tilted fillet-end
  cutter (exact silhouette along the feed) against the section offset by h.
- `surfwalk` — plane sections of the surface, chord deviation, longest τ chord.
- `initial` — the initial path (§5.1) and the start-point rule.
- `adjacent` — candidate step-overs, runs, boundary handling, coverage (§5.2–5.3).
- `correct` — RH/LH corrections with Eq. 2, step-over smoothing, step-forward.
- `isoplanar` — the baseline of ref. [25].
- `metrics`, `paths` (ToolPaths + paths.json), `stage` (plan, artifacts), `plots`.

Conventions are stated in each module's docstring; the ones a user sees:
start point (`initial`), boundary handling (`adjacent`), cutting order and
links, artifact naming (`stage`), iso-planar tuning (`isoplanar`), file format
and rounding (`paths`).
"""
