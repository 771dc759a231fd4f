"""Output: the observers of the time loop, field and table writers, probes, sections, run
folders, plots, burn injury and checkpoints."""
