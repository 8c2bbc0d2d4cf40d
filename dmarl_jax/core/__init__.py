"""The task as pure math: DH robots, forward kinematics, observations,
rewards, counter-based random words, and the reaching environment. Nothing
here learns."""
