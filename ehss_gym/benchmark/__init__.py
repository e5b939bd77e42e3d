"""The benchmark wing: hashed suites of scenarios, the evaluator and its scoring, the leaderboard, submissions.

It builds on the environment core (`ehss_gym` outside this package), which imports nothing from here
(tests/test_layering.py):

- `suite`: suites drawn from documented seeds, their canonical hash, loading; `suites/*.json` the data;
- `runner`: one policy on scenarios of a suite in one vector env batch, per-episode metrics;
- `scoring`: aggregates: bootstrap CIs, Wilson rates, profile, normalised score, paired ratio;
- `backends`: the episodes in this process, local processes or Ray, over chunks of scenario indices;
- `evaluate`: `ehss-gym evaluate`: result files, references, resume, provenance;
- `leaderboard`: `ehss-gym leaderboard`: tables, CSV, JSON and figures per suite;
- `submissions`: `load_policy` (names, entry points, SB3 zips without unpickling), `export_sb3_model`;
- `reproduce`: `ehss-gym reproduce`: the article's four controllers on its three cases.
"""
