"""The application: the command line, the chain of one run (scene), parameter studies,
command-line overrides and the config reference."""
