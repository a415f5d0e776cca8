"""KUKA Fast Robot Interface: wire codec, client (PC side) and controller emulator.

Needs protobuf (the ``[hardware]`` extra). See docs/hardware.md.
"""
