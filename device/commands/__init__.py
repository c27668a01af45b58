"""One module per ``omnihelm`` subcommand; each defines ``register(subparsers)``.

:data:`COMMANDS` is the table the command line is built from: ``omnihelm --help`` lists it without
importing any command module (they pull in numpy, numba and OpenCV); only the module of the
command that runs is imported. A new command is a module here and a row in the table
(``tests/unit/test_cli.py`` checks that every module has its row).
"""

#: command name -> its one-line help (the module is ``device.commands.<name with _ for ->``)
COMMANDS: dict[str, str] = {
    "batch": "a fleet's sessions, place model or eval on Dask (replay, train, eval)",
    "bench": "measure the daemon end to end (fps, latency, stage shares, memory, start)",
    "calib": "camera calibration: show, convert, lift, project, mirror ring, benchmark",
    "classify": "place category of images with a trained model",
    "describe": "whole-image descriptor (LIS) of an image",
    "doctor": "check the installation: devices, groups, audio, numba cache, calibration, "
    "place model, the configuration's sources",
    "eval": "run an evaluation experiment on simulated or recorded data",
    "gps": "print GPS fixes from a receiver, an NMEA log or a session",
    "input": "show each press of the wearer's button and the command it gives",
    "imu": "print IMU samples from a chip, a CSV table or a session",
    "layout": "the floor plan around the camera from one image",
    "lines": "scene lines and vanishing points of an image",
    "match": "match the interest points of two images (MI/CC with proximity)",
    "odometry": "the camera's trajectory from recorded frames (TUM file)",
    "probe": "list cameras, DepthAI boards, I2C IMUs, serial ports, buttons and audio outputs",
    "record": "record camera, IMU and GPS into one MCAP session file",
    "replay": "run the pipeline on a recorded session (same events on every run)",
    "run": "run the helmet daemon (default: the simulated helmet on a built-in route)",
    "say": "test the voice: say TEXT through [speech] (exit 1 if it cannot play)",
    "sim": "simulate the helmet in a generated building; write a data set or an MCAP session",
    "train": "build a place model from labelled images or a simulated session (--sim: the "
    "simulated helmet's)",
    "warm-up": "compile every numba kernel into the cache (the set-up step runs it)",
}


def module_name(command: str) -> str:
    """The module of ``command``: ``warm-up`` -> ``device.commands.warm_up``."""
    return f"{__name__}.{command.replace('-', '_')}"
