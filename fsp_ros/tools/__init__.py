"""The tools: command line, paper report, benchmarks, demo and the node-process launcher."""
