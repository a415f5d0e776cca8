"""The adapters to real hardware (layer L6); each needs the ``[hardware]`` extra.

``hardware.fri``: the KUKA Fast Robot Interface, its wire codec, the client (the
PC side) and a controller emulator. Importing this package needs nothing
beyond the core; importing ``hardware.fri`` needs protobuf.
"""
