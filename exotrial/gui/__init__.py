"""exotrial.gui"""
