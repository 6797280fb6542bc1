"""The navigation world, the runner, the command line."""
