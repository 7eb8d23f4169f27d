"""The plan viewer: one offline HTML page (three.js, bundled) animating a plan, and stills
taken with headless Chromium. :mod:`.data` computes what is drawn, :mod:`.page` writes the
page, :mod:`.browser` drives Chromium."""
