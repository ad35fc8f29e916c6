# Sobol global sensitivity indices.
