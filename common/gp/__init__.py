"""Genetic programming over program trees: `operators` (grow, crossover, mutation),
`evolution` (one population's seeded loop, usable alone or as an island),
`checkpoint` (a population as bytes, to resume bit-identically) and
`generation_report` (what each generation reports). The trees themselves are
`islandgp.common.program`; migration policies are `islandgp.common.migration`, below
the settings that name them."""
