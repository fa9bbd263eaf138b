// MathJax 3 settings (SVG output, from the copy the site ships) for pymdownx.arithmatex (generic mode), as mkdocs-material
// documents them: typeset only the spans and blocks arithmatex marks, and again
// after each page change of instant navigation.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true
  },
  svg: {fontCache: "global"},
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex"
  }
};

document$.subscribe(() => {
  MathJax.startup.output.clearCache();
  MathJax.typesetClear();
  MathJax.texReset();
  MathJax.typesetPromise();
});
