# SLSQP on the metamodel.
