"""The five co-simulation FMUs (pythonfmu) and the build step that turns their folders into .fmu files."""
