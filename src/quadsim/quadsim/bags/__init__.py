"""Bags: rosbag2 (ROS 2 Jazzy) MCAP bags, written and read; the first room, it knows no flight.

- :mod:`~quadsim.bags.format`: what a bag is (errors, QoS profiles, the metadata YAML);
- :mod:`~quadsim.bags.schemas`: message definition text, RIHS01 type hashes, the CDR trim;
- :mod:`~quadsim.bags.writer`: :class:`~quadsim.bags.writer.BagWriter` (on ``mcap.writer``);
- :mod:`~quadsim.bags.reader`: :class:`~quadsim.bags.reader.BagReader`, damaged bags included, over
  :mod:`~quadsim.bags.mcap_scan` (one MCAP file read defensively); no rclpy, bytes out;
- :mod:`~quadsim.bags.rosmsg`: bytes -> an rclpy message of any type (the reading side's one rclpy import);
- :mod:`~quadsim.bags.info`: ``quadsim info``; :mod:`~quadsim.bags.diff`: two bags compared.

May import: ``quad_common``, rclpy's serialization, the message packages and libraries; nothing
else of ``quadsim`` (``test/test_layers.py``).
"""
