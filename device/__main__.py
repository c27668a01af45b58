"""``python -m device`` runs the ``omnihelm`` command line."""

from device.cli import main

if __name__ == "__main__":  # not when a worker process of omnihelm batch imports it again
    raise SystemExit(main())
