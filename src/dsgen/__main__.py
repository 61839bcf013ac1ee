"""`python -m dsgen ...` (and `torchrun -m dsgen train ...`) runs the command line."""

from dsgen.entry import main

main()
