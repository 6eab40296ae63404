"""Analysis of results: statistics and the decision rule, the paper's claims, the report's and the
study's tables, the figures and Figure 1's trace."""
