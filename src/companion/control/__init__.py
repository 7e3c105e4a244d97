"""NSB tasks, the null-space composer, the supervisor and the limits: pure functions, no I/O."""
