"""How every figure of the suite ends: its title, a tight layout, the PNG written, closed."""


def save_figure(fig, output, title=None, dpi=110):
    """Write ``fig`` into ``output`` (a PNG) and close it; return ``output``.

    Args:
        fig: a matplotlib Figure (made with pyplot: it is closed there).
        output: the file's path.
        title: the figure's title (``suptitle``, 10 pt), or None for none.
        dpi: the resolution, dots per inch.
    """
    import matplotlib.pyplot as plt

    if title is not None:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(output, dpi=dpi)
    plt.close(fig)
    return output
