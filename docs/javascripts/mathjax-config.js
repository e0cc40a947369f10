// MathJax 3 for pymdownx.arithmatex (generic mode): typeset only the spans and blocks it marks.
// The fonts come from docs/javascripts/mathjax/output/chtml/fonts/ next to tex-chtml.js (no network).
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex",
    enableMenu: false,
  },
};
