"""The crash envelope (issue 16): envelope files, firmware-in-the-loop drops over them on the one executor
(mrseat.batch), their injury probabilities and report, and robust multi-objective tuning over them."""
