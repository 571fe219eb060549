"""exotrial.control: the paper's controller (Figure 3, eqs. 1-7) and its analysis. No I/O."""
