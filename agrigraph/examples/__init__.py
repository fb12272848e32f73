"""Small domain-free nodes used by the quickstart, the demo graph and the runtime tests."""
