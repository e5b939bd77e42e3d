"""`ehss-gym tune`: the gains of the classical rivals (`baselines.tuned`), tuned on training scenarios only.

- `grid`: omega0 x a common scale of k3, kr (`--method grid`, the rivals eso-arise-tuned*);
- `tpe`: optuna's TPE over all of ESO-ARISE's gains (`--method tpe`, the rivals eso-arise-tpe*);
- `gainsets`: many gain sets on the same scenarios in one batch, scored per episode (used by both and by the
  studies).
"""
