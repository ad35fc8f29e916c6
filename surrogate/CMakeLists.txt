# Hardy-multiquadric RBF metamodel.
