"""The shared core, the bottom layer: errors, file helpers (atomic writes, PNG, JSON), progress
bars and transforms. Imports nothing else of evgrasp and no MuJoCo."""
