"""The paper's own algorithms: disc pseudo-dynamics, ballistic deposition, lattice automata A and B."""
