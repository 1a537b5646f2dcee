"""The benchmark suites' names, importable without torch (the CLI's ``bench --help`` lists them)."""

__all__ = ["SUITES", "GP_VARIANTS", "SYNTHETIC", "SYNTHETIC_WIDE"]

SUITES = ("gp-prior", "synthetic", "synthetic-wide", "hpobench", "fcnet", "nasbench201", "sklearn-grids")

GP_VARIANTS = {
    "in": {},
    "short-ls": {"lengthscale_range": (0.03, 0.07)},
    "long-ls": {"lengthscale_range": (0.5, 1.5)},
    "noisy": {"noise_prob": 1.0, "noise_range": (0.1, 0.1)},
    "log": {},  # the "in" functions, observed through a log (icee_bo.benchmarks.suites.OUTPUT_TRANSFORMS)
    "power": {},  # the "in" functions, observed through a 4th power
}

# name: (constructor kwargs for each dimension it runs at); None = its standard dimension
SYNTHETIC = {
    "Branin": [None], "SixHumpCamel": [None], "Ackley": [2, 4, 8], "Levy": [2, 4, 8],
    "Rosenbrock": [2, 4, 8], "Michalewicz": [2, 4, 8], "DropWave": [None], "EggHolder": [None],
    "HolderTable": [None], "Hartmann": [3, 6], "StyblinskiTang": [2, 4, 8], "Shekel": [None],
    "Beale": [None], "Griewank": [2, 4, 8],
}

# the ``synthetic-wide`` suite: BoTorch's test functions of a free dimension, above the 8 columns of SYNTHETIC
SYNTHETIC_WIDE = {
    "Ackley": [12, 16], "Levy": [12, 16], "Rosenbrock": [12, 16], "Michalewicz": [10], "StyblinskiTang": [12, 16],
    "Griewank": [12, 16], "Rastrigin": [12, 16], "Powell": [12, 16], "DixonPrice": [12, 16],
}
