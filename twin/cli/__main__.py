"""``python -m twin.cli …``: the same command line as ``twin …``."""
from twin.cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in the tests
    main(prog_name="twin")
