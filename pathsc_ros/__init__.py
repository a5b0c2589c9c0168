"""The nodes' own library: process environment, node support, QoS, message conversions,
packets and bags.

What a node imports. Algorithms live in :mod:`pathsc`; applications (launcher, demo, tools)
in :mod:`pathsc_apps`, above the nodes: nothing here imports a node package.
"""
