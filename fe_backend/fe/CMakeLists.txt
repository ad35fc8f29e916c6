# General finite-strain FE core. Never includes the arm model.
