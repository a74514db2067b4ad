"""The interactive RawK demo in a window (what ``rawk view`` opens).

    python examples/window_demo.py [SCENE] [--width W --height H] [--preset P] [--set k=v]
                                   [--frames N --screenshot out.png] [--no-overlay]

Without SCENE the demo hall opens with its lights moving. H shows the keys.
"""
import sys

from rawk.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["view", *sys.argv[1:]]))
