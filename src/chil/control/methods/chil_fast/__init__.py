"""chil-fast: ChiL with line-shape steps and a crosstalk Jacobian learned from the readings."""
