# Examples: programs that use only the installed public API.
