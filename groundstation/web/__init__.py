"""The live map in a browser (`groundstation web`: `server`), what it shows and accepts (`mapdata`,
pure), its page (`static/`), and the run's self-contained HTML report (`htmlreport`)."""
