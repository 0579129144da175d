"""paper.py: the numbers of the paper (Zhou et al., 2019), the one place they are written.

Tables I and II, in the authors' convention on the authors' data: the normalised MSE
at 5 and 40 predicted steps, mean and standard deviation over their runs.
"""

TABLE1 = {  # method -> simulator -> horizon -> (mean, std)
    "nri": {"boids": {5: (0.4288, 0.0182), 40: (17.45, 1.00)}, "social": {5: (0.4374, 0.0179), 40: (19.61, 0.43)},
            "chaser": {5: (0.1391, 0.0006), 40: (14.23, 0.05)}},
    "lstm": {"boids": {5: (0.8992, 0.0098), 40: (41.20, 0.24)}, "social": {5: (1.2241, 0.0098), 40: (42.88, 0.75)},
             "chaser": {5: (0.2013, 0.0020), 40: (126.3, 3.5)}},
    "swarmnet-no-context": {"boids": {5: (0.2813, 0.0012), 40: (10.47, 0.91)},
                            "social": {5: (0.1000, 0.0050), 40: (3.855, 0.305)},
                            "chaser": {5: (0.0152, 0.0002), 40: (3.691, 0.042)}},
    "swarmnet": {"boids": {5: (0.2338, 0.0024), 40: (2.778, 0.066)}, "social": {5: (0.0317, 0.0019), 40: (0.484, 0.023)},
                 "chaser": {5: (0.0152, 0.0002), 40: (3.691, 0.042)}},
}
TABLE2 = {  # method -> horizon -> (mean, std), Boids
    "nri": {5: (0.4288, 0.0182), 40: (17.45, 1.00)},
    "decoder": {5: (0.2654, 0.0070), 40: (3.639, 0.075)},
    "decoder-context": {5: (0.2717, 0.0034), 40: (3.873, 0.090)},
    "decoder-conv": {5: (0.2584, 0.0040), 40: (3.916, 0.388)},
    "decoder-conv-context": {5: (0.2491, 0.0018), 40: (3.101, 0.046)},
    "swarmnet": {5: (0.2338, 0.0024), 40: (2.778, 0.066)},
}


def swarmnet_table1(simulator):
    """SwarmNet (with context)'s Table I figures for `simulator`: {horizon: mean}."""
    return {horizon: mean for horizon, (mean, _) in TABLE1["swarmnet"][simulator].items()}
