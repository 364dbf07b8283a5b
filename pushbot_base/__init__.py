"""The shared base under every layer: writing a file whole or not at all (`files`), progress
bars drawn on a terminal only (`progress`) and the top-down mask grid (`topdown`). Imports
nothing else of the project's; every other package may import it.
"""
