"""`ehss-gym sweep`: `stages` trains every (group, seed) of a sweep file (`agents/sweeps/*.yml`), evaluates the
models on the benchmark suites and reports; `aggregate` summarises the groups across seeds the way rliable
does."""
