"""`fascdf build`: the bundled blocks as FMUs (pythonfmu FMI 2 and FMI 3, compiled C)."""
