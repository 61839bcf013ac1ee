"""dsgen's tests: one folder per package of src/dsgen (ground/ for its top-level modules), the
cross-cutting ones (command line, safety, layers, packaging) here beside the shared helpers."""
