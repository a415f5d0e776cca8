"""The adapters to real hardware (layer L6); each needs the ``[hardware]`` extra.

``hardware.fri``: the KUKA Fast Robot Interface, its wire codec, the client (the
PC side) and a controller emulator. The deploy modules beside it: the keypoint
datagram (``keypoint_stream``, core only), the deploy loop (``runner``), its
session and dry run (``dry_run``), log and judge. Importing this package needs
nothing beyond the core; importing ``hardware.fri`` (and the runner) needs protobuf.
"""
