# Small, focused example programs.
