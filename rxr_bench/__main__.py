from rxr_bench.cli import entry

entry()
