"""How work runs: signals that stop a run cleanly, processes forked for it, and what is said
when one of them ends without its result."""
