"""exotrial.analysis"""
