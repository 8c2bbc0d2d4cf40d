"""The task as pure math: DH robots, forward kinematics, observations,
rewards (one module per kind), counter-based random words, the reaching
environment, the convergence definitions of a finished run's episodes, and
the registry by which rewards, learners and architectures are found by
file name. Nothing here learns."""
