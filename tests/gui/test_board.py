"""The board's tiles: which are current for the newest edit."""

import numpy as np

from pencilstudio.gui.board import Board, Tile


def _tile(key, box, generation) -> Tile:
    image = np.zeros((box[1] - box[0], box[3] - box[2], 4), np.uint8)
    return Tile(key, box, generation, image, image, None, image)


def test_an_edit_restamps_the_current_tiles_it_leaves_alone():
    board = Board(budget=1 << 30)
    board.put(_tile((0, 0, 0), (0, 8, 0, 8), 1))
    board.put(_tile((0, 0, 1), (0, 8, 8, 16), 1))
    board.advance(2, (0, 8, 10, 12))  # a stroke inside the second tile
    assert board.current((0, 0, 0), 2)
    assert not board.current((0, 0, 1), 2)


def test_a_tile_an_edit_made_stale_stays_stale_through_edits_elsewhere():
    """An edit of everywhere (a slider) makes every tile stale; a stroke elsewhere
    before they are made again must not make them current: they still show the
    drawing from before the slider moved."""
    board = Board(budget=1 << 30)
    board.put(_tile((0, 0, 0), (0, 8, 0, 8), 1))
    board.advance(2, None)
    board.advance(3, (100, 110, 100, 110))
    assert not board.current((0, 0, 0), 3)
    board.put(_tile((0, 0, 0), (0, 8, 0, 8), 3))  # made again for the newest state
    board.advance(4, (100, 110, 100, 110))
    assert board.current((0, 0, 0), 4)
