"""Research, benchmark and demo tools built on the companion and the SITL."""
