"""The live DP console: ``azimuthsim serve`` (docs/console.md)."""
