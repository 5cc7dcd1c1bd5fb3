"""The command line: parses, loads, calls the library, prints and saves. Nothing else."""
