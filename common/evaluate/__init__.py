"""Running programs in rooms and scoring them: `evaluator` (the `Evaluator`: packs,
caches, unpacks), `packing` (rooms, programs and the world as flat arrays),
`spec_robot_kernel` and `any_robot_kernel` (the compiled kernels, each with its
parallel batch driver), `kernel_steps` (the compiled steps both kernels share) and
`program_results` (what a run gives back: scores, visits, traces)."""
