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


class _Counted(Tile):
    """A tile that counts the reads of its size."""

    reads = 0

    @property
    def nbytes(self) -> int:
        _Counted.reads += 1
        return super().nbytes


def test_a_put_reads_the_size_of_no_tile_but_its_own_within_the_budget():
    """A put keeps the board's total as tiles come and go: it does not walk every
    tile held (30 tiles land per edit of a 1600 x 1000 view at 100 %)."""
    board = Board(budget=1 << 30)
    for tx in range(50):
        board.put(_Counted((0, 0, tx), (0, 8, 8 * tx, 8 * tx + 8), 1, *_images(8)))
    _Counted.reads = 0
    board.put(_Counted((0, 1, 0), (8, 16, 0, 8), 1, *_images(8)))
    assert _Counted.reads == 1


def _images(side):
    image = np.zeros((side, side, 4), np.uint8)
    return image, image, None, image


def test_the_total_follows_the_tiles_through_puts_levels_drops_and_the_budget():
    one = 3 * 8 * 8 * 4  # (a tile's three images)
    board = Board(budget=4 * one)
    for tx in range(3):
        board.put(_tile((0, 0, tx), (0, 8, 8 * tx, 8 * tx + 8), 1))
    board.put(_tile((0, 0, 1), (0, 8, 8, 16), 2))  # (made again: replaces)
    assert board.nbytes == 3 * one
    board.put(_tile((0, 0, 3), (0, 8, 24, 32), 2))
    board.put(_tile((0, 0, 4), (0, 8, 32, 40), 2), keep=[(0, 0, 4)])  # one over: one goes
    assert len(board.tiles) == 4 and board.nbytes == 4 * one
    board.drop_before(2)
    assert board.nbytes == sum(t.nbytes for t in board.tiles.values()) == 3 * one
    board.put(_tile((1, 0, 0), (0, 8, 0, 8), 2))
    board.set_level(1)
    assert list(board.tiles) == [(1, 0, 0)] and board.nbytes == one
    board.clear()
    assert board.nbytes == 0
